"""Configuration files shipped with wmr-hil (package data, ``wmr_hil.configs``)."""
