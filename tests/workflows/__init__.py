"""Tests of bayesupdate.workflows."""
