"""The gRPC stubs of gestyle.v1, generated from proto/gestyle/v1/gestyle.proto
when the package is built (gestyle_stubs.py); never edited or committed."""
