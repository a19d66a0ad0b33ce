"""Tests of bayesupdate.modal."""
