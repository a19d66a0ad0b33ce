"""Tests of bayesupdate.fem."""
