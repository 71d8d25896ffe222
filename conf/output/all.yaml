# Output types evaluated for every run: the Bezier head, the mask head (raster decoder) and their
# fusion. Bezier and fusion need the Bezier head (heads.bezier=true).
types: [bezier, mask, fusion]
