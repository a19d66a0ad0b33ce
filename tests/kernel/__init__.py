"""Tests of bayesupdate.kernel."""
