"""The standard dataset specs (JSON files), installed as package data of smcbench."""
