# The mask-head baseline: offset and height heads, no Bezier head (use with attention=ma matcher=mm output=mask).
offset: true
height: true
bezier: false
