"""Tests of bayesupdate.measured."""
