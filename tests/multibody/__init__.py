"""Tests of ornithopter.multibody."""
