"""Tests of bayesupdate.io."""
