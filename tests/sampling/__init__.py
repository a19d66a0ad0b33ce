"""Tests of bayesupdate.sampling."""
