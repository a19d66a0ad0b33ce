"""Tests of bayesupdate.experiments."""
