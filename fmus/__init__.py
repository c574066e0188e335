"""C sources of the plant FMUs shipped with wmr-hil (package data, ``wmr_hil.fmus``)."""
