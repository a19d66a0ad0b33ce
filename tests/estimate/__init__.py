"""Tests of bayesupdate.estimate."""
