"""Tests of bayesupdate.discovery."""
