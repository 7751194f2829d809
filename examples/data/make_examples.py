"""Write the example data of docs/guide/own-sea.md (run from the repository root):

* ``w2_spectrum.csv``: the built-in W2 buoy spectrum (components/data/buoy_spectra.csv) as a
  plain CSV spectrum, the values written so that they read back as the same doubles;
* ``w2_record.csv``: a synthetic buoy record of 1200 s at 1.28 Hz (a Datawell buoy's rate) of
  the sea W2 (seed 7, 256 frequencies at random, with its second-order terms, as a real record
  holds them), rounded to the millimetre like a buoy's output;
* ``w2_ndbc.txt``: an NDBC spectral wave density file (the historical format) of three hourly
  spectra, W2 on NDBC's 47 frequency bins scaled by 0.8, 1 and 1.2;
* ``w2_cdip.nc``: the same three spectra on CDIP's 64 bins as a CDIP netCDF file (needs the
  ``buoy`` extra's netCDF4).

    python examples/data/make_examples.py

The NDBC and CDIP writers follow the formats' documentation (NDBC: "Measurement Descriptions
and Units" and the historical data files, a '#' header since 2007; CDIP: the variables of its
THREDDS archive files) and are what the tests write their buoy files with.
"""
from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Sequence

import numpy as np

from components.waves.field import WaveField
from components.waves.spectrum import buoy_spectrum

HERE = Path(__file__).resolve().parent
RATE = 1.28        # Hz
DURATION = 1200.0  # s
# NDBC's frequency bins (Hz): 0.02, 0.0325 to 0.0925 by 0.005, 0.10 to 0.35 by 0.01, 0.365 to
# 0.485 by 0.02.
NDBC_FREQUENCIES = np.array([0.02] + [round(0.0325 + 0.005 * i, 4) for i in range(13)]
                            + [round(0.10 + 0.01 * i, 2) for i in range(26)]
                            + [round(0.365 + 0.02 * i, 3) for i in range(7)])
# 64 bins like CDIP's (Hz): 0.025 to 0.095 by 0.005, 0.10 to 0.58 by 0.01.
CDIP_FREQUENCIES = np.array([round(0.025 + 0.005 * i, 3) for i in range(15)]
                            + [round(0.10 + 0.01 * i, 2) for i in range(49)])
TIMES = (dt.datetime(2023, 1, 1, 0, 40), dt.datetime(2023, 1, 1, 1, 40), dt.datetime(2023, 1, 1, 2, 40))
SCALES = (0.8, 1.0, 1.2)


def spectrum_csv() -> str:
    f, S = buoy_spectrum("W2")
    lines = ["# The W2 buoy spectrum of the paper's Table I (54 m of water), one-sided",
             "frequency [Hz],density [m^2/Hz]"]
    lines += [f"{float(fi)!r},{float(si)!r}" for fi, si in zip(f, S)]
    return "\n".join(lines) + "\n"


def record_csv() -> str:
    sea = WaveField(sea_state="W2", wave_seed=7, n_components=256, frequency_spacing="random").waves
    t = np.arange(int(round(DURATION * RATE))) / RATE
    zeta = sea.elevation(0.0, t)
    lines = ["# A synthetic buoy record: sea W2 (seed 7, second order), 1.28 Hz, rounded to 1 mm",
             "time [s],elevation [m]"]
    lines += [f"{ti:.5f},{zi:.3f}" for ti, zi in zip(t, zeta)]
    return "\n".join(lines) + "\n"


def w2_on(f: np.ndarray) -> np.ndarray:
    """The W2 spectrum interpolated onto ``f`` (zero outside its bins)."""
    return np.interp(f, *buoy_spectrum("W2"), left=0.0, right=0.0)


def ndbc_text(times: Sequence[dt.datetime], f: np.ndarray, S: np.ndarray, variant: str = "historical") -> str:
    """An NDBC spectral wave density file of the spectra S[time, f] [m^2/Hz], densities to two
    decimals as NDBC writes them. variant: "historical" ('#YY  MM DD hh mm' and the
    frequencies as the header, oldest first), "old" (before 2007: 'YYYY MM DD hh', no '#') or
    "realtime" (the .data_spec files: 'value (frequency)' pairs, the frequency to three
    decimals as NDBC prints it, and the separation frequency, newest first)."""
    rows = list(zip(times, S))
    if variant == "historical":
        out = ["#YY  MM DD hh mm " + " ".join(f"{x:.4f}"[1:] for x in f)]
        out += [t.strftime("%Y %m %d %H %M ") + " ".join(f"{v:6.2f}" for v in s) for t, s in rows]
    elif variant == "old":
        out = ["YYYY MM DD hh " + " ".join(f"{x:.4f}"[1:] for x in f)]
        out += [t.strftime("%Y %m %d %H ") + " ".join(f"{v:6.2f}" for v in s) for t, s in rows]
    elif variant == "realtime":
        out = ["#YY  MM DD hh mm Sep_Freq  < spec_1 (freq_1) spec_2 (freq_2) spec_3 (freq_3) ... >"]
        out += [t.strftime("%Y %m %d %H %M  0.120 ") + " ".join(f"{v:.3f} ({x:.3f})" for v, x in zip(s, f))
                for t, s in reversed(rows)]
    else:
        raise ValueError(f"unknown NDBC variant {variant!r}")
    return "\n".join(out) + "\n"


def write_cdip(path: Path, times: Sequence[dt.datetime], f: np.ndarray, S: np.ndarray) -> None:
    """A CDIP netCDF spectral file: waveEnergyDensity [meter^2 second] (float32, fill -999.99)
    over waveTime [seconds since 1970-01-01 UTC] and waveFrequency [hertz], waveBandwidth and
    metaStationName as CDIP's archive files have them."""
    import netCDF4

    epoch = dt.datetime(1970, 1, 1)
    with netCDF4.Dataset(str(path), "w", format="NETCDF4") as nc:
        nc.createDimension("waveTime", len(times))
        nc.createDimension("waveFrequency", f.size)
        nc.createDimension("metaStationNameLength", 64)
        v = nc.createVariable("waveTime", "i4", ("waveTime",))
        v.units, v.standard_name = "seconds since 1970-01-01 00:00:00 UTC", "time"
        v[:] = [int((t - epoch).total_seconds()) for t in times]
        v = nc.createVariable("waveFrequency", "f4", ("waveFrequency",))
        v.units, v.long_name = "hertz", "band center frequency"
        v[:] = f
        v = nc.createVariable("waveBandwidth", "f4", ("waveFrequency",))
        v.units = "hertz"
        v[:] = np.gradient(f)
        v = nc.createVariable("waveEnergyDensity", "f4", ("waveTime", "waveFrequency"), fill_value=-999.99)
        v.units, v.long_name = "meter^2 second", "band energy density"
        v.standard_name = "sea_surface_wave_variance_spectral_density"
        v[:] = S
        v = nc.createVariable("metaStationName", "S1", ("metaStationNameLength",))
        v[:] = netCDF4.stringtochar(np.array(["EXAMPLE BUOY (synthetic W2)".ljust(64)], "S64"))[0]


def ndbc_example() -> str:
    return ndbc_text(TIMES, NDBC_FREQUENCIES, np.array([s * w2_on(NDBC_FREQUENCIES) for s in SCALES]))


FILES = {"w2_spectrum.csv": spectrum_csv, "w2_record.csv": record_csv, "w2_ndbc.txt": ndbc_example}

if __name__ == "__main__":
    for name, make in FILES.items():
        (HERE / name).write_text(make())
        print(f"wrote {HERE.name}/{name}")
    write_cdip(HERE / "w2_cdip.nc", TIMES, CDIP_FREQUENCIES,
               np.array([s * w2_on(CDIP_FREQUENCIES) for s in SCALES], dtype=np.float32))
    print(f"wrote {HERE.name}/w2_cdip.nc")
