"""Tests of bayesupdate.report."""
