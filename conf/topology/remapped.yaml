# Score TOP_ll in the remapped mode only.
modes: [remapped]
