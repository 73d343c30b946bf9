"""unified-net task plugin: the field's L/T/X marks as blobs (see line_marks.task)."""
