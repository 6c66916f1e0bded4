# Sensor set and noise model (docs/sensors.md). SI units; every value with its unit and provenance.
# A noise density rho is one-sided white noise, so one reading sampled at dt has sigma = rho / sqrt(2 dt).
sensors:
  - body_leading_accel        # vertical accelerometer on the body floor over the leading bogie
  - body_trailing_accel       # ... over the trailing bogie
  - bogie_leading_accel       # vertical accelerometer on the leading bogie frame
  - bogie_trailing_accel
  - secondary_leading_deflection   # displacement transducer across the leading secondary suspension
  - secondary_trailing_deflection
noise: typical                # which of the levels below the sim applies and the filter is designed for
seed: 2                       # sensor-noise seed (numpy PCG64), independent of the track seed
accelerometer_bias: {value: 0.0, unit: m/s^2, source: "none by default; the estimator refuses a nonzero bias"}
levels:
  ideal:
    accelerometer: {value: 0.0, unit: (m/s^2)/sqrt(Hz), source: "noise-free reference"}
    deflection:    {value: 0.0, unit: m/sqrt(Hz),       source: "noise-free reference"}
  typical:
    accelerometer: {value: 2.5e-4, unit: (m/s^2)/sqrt(Hz), source: "25 ug/sqrt(Hz): low-noise MEMS accelerometer (ADXL355 datasheet, 22.5 ug/sqrt(Hz))"}
    deflection:    {value: 1.0e-6, unit: m/sqrt(Hz),       source: "engineering estimate: LVDT over +-50 mm, 16-bit conditioning (22 um RMS at 1 kHz)"}
  poor:
    accelerometer: {value: 3.0e-3, unit: (m/s^2)/sqrt(Hz), source: "300 ug/sqrt(Hz): general-purpose MEMS accelerometer (ADXL335 datasheet, z axis)"}
    deflection:    {value: 1.0e-5, unit: m/sqrt(Hz),       source: "engineering estimate: ten times the typical transducer (0.22 mm RMS at 1 kHz)"}
