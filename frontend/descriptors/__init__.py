"""Image descriptors: plain functions from images to arrays."""
