# FarB: city-held-out fold (real AV2: train MIA+rest, val PIT).
# No geographic overlap, no shared cities: robust geographic generalisation.
name: farB
release_file: null
