# Score TOP_ll in the fixed mode only.
modes: [fixed]
