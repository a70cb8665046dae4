# Load-cell calibration (load_cell_reader): force F = (counts - offset) * scale.
#   offset: ADC counts at zero force (tare); scale: N/count (span); adc_scale: mV/count of
#   the IIO channel when calibrated (null on the sim backend).
# Written by load_cell_reader's tare and calibrate_span services; hand edits are kept only
# until the next calibration.
# Shipped values match the simulated plant's ADC model (mts_core.plant.config.LoadCellConfig:
# 7400 counts/N, offsets +12000 / -8000 counts), so the sim reads the right force untared.
cells:
  left:
    offset: 12000.0
    scale: 0.00013513513513513514
    adc_scale: null
  right:
    offset: -8000.0
    scale: 0.00013513513513513514
    adc_scale: null
