"""Tests of studies and benchmark scripts."""
