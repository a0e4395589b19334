"""``jaxsel.export``: read and write ``mask.json``, the file downstream code consumes (the
stable public path of ``jaxsel.io.export``)."""

from jaxsel.io.export import SCHEMA_VERSION, load_mask, mask_document, save_mask, schema

__all__ = ["SCHEMA_VERSION", "load_mask", "mask_document", "save_mask", "schema"]
