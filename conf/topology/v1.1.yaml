# Score TOP_ll in the v1.1 mode only.
modes: [v1.1]
