"""vfilc: an executable companion to VFILC (Masuya, Tsuji, Sakaino).

One module per concept of the paper:

- :mod:`vfilc.config`    every experiment parameter, validated in one place
- :mod:`vfilc.ilc`       the PID-type iterative learning control of equation 1
- :mod:`vfilc.frequency` the real motion frequency from peak intervals
- :mod:`vfilc.vfil`      VFIL resampling and the non-VFIL baseline
- :mod:`vfilc.model`     the LSTM, its normalisation, training and a fast step
- :mod:`vfilc.plots`     the paper's figure kinds
"""

__version__ = "0.1.0"
