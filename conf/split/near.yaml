# Near (Lilja et al.): val logs lie wholly inside val zones of cities that are also trained on.
# No geographic overlap, shared cities: within-city generalisation.
name: near
release_file: null
