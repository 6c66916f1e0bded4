# Default side-view vehicle (docs/vehicle.md, "Parameters"). SI units; every value with its unit and provenance.
# Source of the physical set: the Loughborough standard vertical vehicle, public MATLAB reproduction of
# Jiang, Matamoros-Sanchez, Goodall, Smith, Vehicle System Dynamics 50 (2012) ("LSVV" below).
# The airspring is given in its series form (Ksz, Krz, Crz) as LSVV gives it; the model converts it
# exactly (same impedance) to the paper's parallel form Ks, Kr, Cs (see railmpc_core.params).
body_mass:            {value: 38000.0,  unit: kg,      source: "LSVV mv"}
body_pitch_inertia:   {value: 2.31e6,   unit: kg m^2,  source: "LSVV Iv"}
bogie_mass:           {value: 2500.0,   unit: kg,      source: "LSVV mb"}
half_bogie_spacing:   {value: 9.5,      unit: m,       source: "LSVV lv (half distance between bogie centres)"}
airspring_bag_stiffness:       {value: 1.016e6, unit: N/m,   source: "LSVV Ksz (series form)"}
airspring_reservoir_stiffness: {value: 0.508e6, unit: N/m,   source: "LSVV Krz (series form)"}
airspring_orifice_damping:     {value: 64.11e3, unit: N s/m, source: "LSVV Crz (series form)"}
primary_stiffness:    {value: 9.87e6,   unit: N/m,     source: "LSVV 4.935e6 N/m per wheelset, two wheelsets per bogie"}
primary_damping:      {value: 101.48e3, unit: N s/m,   source: "LSVV 50.74e3 N s/m per wheelset, two wheelsets per bogie"}
speed:                {value: 55.0,     unit: m/s,     source: "LSVV V"}
track_roughness:      {value: 2.5e-7,   unit: m,       source: "LSVV Ar, S(n) = Ar/n^2 one-sided, n in cycles/m"}
sample_time:          {value: 0.001,    unit: s,       source: "the paper (Orukpe et al. 2008, Section 4)"}
