"""The output folders: the atomic writer, the run folder's format and readers, folder locks."""
