"""Tests of bayesupdate.cli."""
