"""Exports of planned missions to the formats fleet managers use (VDA 5050 orders)."""
