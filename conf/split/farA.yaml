# FarA: city-held-out fold (real AV2: train PIT+MIA, val the rest).
# No geographic overlap, no shared cities: robust geographic generalisation.
name: farA
release_file: null
