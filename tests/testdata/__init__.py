"""Tests of bayesupdate.testdata."""
