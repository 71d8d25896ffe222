# FarC: city-held-out fold (real AV2: train PIT+rest, val MIA).
# No geographic overlap, no shared cities: robust geographic generalisation.
name: farC
release_file: null
