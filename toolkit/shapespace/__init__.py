"""Shape variation: morphing and principal-component shape spaces."""
