"""Golden values for ug-audio, computed independently with numpy, scipy and librosa.

    pip install numpy scipy librosa
    python3 scripts/golden_audio.py > crates/ug-audio/tests/fixtures/golden_audio.json

- stft_power: numpy rfft of frames of a fixed three-tone signal, windowed with scipy's periodic
  Hann (400 samples), zero-padded to 512: the FBANK96 power spectrum.
- htk_mel: librosa.filters.mel(sr=16000, n_fft=512, n_mels=80, fmin=0, fmax=8000, htk=True,
  norm=None), the FBANK96 filterbank, as the non-zero weights of each filter.
- slaney_mel: librosa.filters.mel(sr=16000, n_fft=2048, n_mels=128) (Slaney scale, area
  normalisation), the onset detector's filterbank.
- onset_*: librosa.onset.onset_strength and onset_detect (defaults, hop 512) on SPEC T13's
  burst signal and on an amplitude-modulated tone.
Signals are defined by formulas so the Rust tests rebuild them exactly.
"""
import json
import sys

import librosa
import numpy as np
import scipy.signal

SR = 16000


def three_tones(n):
    t = np.arange(n) / SR
    return (0.3 * np.sin(2 * np.pi * 440 * t) + 0.2 * np.sin(2 * np.pi * 1234.5 * t + 0.3)
            + 0.1 * np.sin(2 * np.pi * 3000 * t) * np.cos(2 * np.pi * 3 * t))


def bursts():
    """SPEC T13: 4 s of silence with 5 ms bursts of a 1 kHz tone (0.8) at 0.5, 1.0, ..., 3.5 s."""
    y = np.zeros(4 * SR)
    for k in range(1, 8):
        start = int(round(0.5 * k * SR))
        n = np.arange(int(0.005 * SR))
        y[start:start + len(n)] = 0.8 * np.sin(2 * np.pi * 1000 * n / SR)
    return y


def modulated():
    """3 s of a 300 Hz tone whose amplitude follows syllable-like bumps at 4 Hz."""
    t = np.arange(3 * SR) / SR
    env = np.maximum(0.0, np.sin(2 * np.pi * 4 * t)) ** 3
    return 0.5 * env * np.sin(2 * np.pi * 300 * t)


def sparse_rows(m):
    rows = []
    for row in m:
        nz = np.nonzero(row)[0]
        first = int(nz[0]) if len(nz) else 0
        last = int(nz[-1]) + 1 if len(nz) else 0
        rows.append({"first": first, "weights": [float(v) for v in row[first:last]]})
    return rows


def onset(y):
    env = librosa.onset.onset_strength(y=y.astype(np.float32), sr=SR)
    frames = librosa.onset.onset_detect(onset_envelope=env, sr=SR)
    return {"envelope": [float(v) for v in env], "frames": [int(f) for f in frames]}


def main():
    x = three_tones(4000)
    window = scipy.signal.get_window("hann", 400, fftbins=True)
    stft = {}
    for k in (0, 3, 7):
        frame = np.zeros(512)
        frame[:400] = x[320 * k:320 * k + 400] * window
        stft[str(k)] = [float(v) for v in np.abs(np.fft.rfft(frame)) ** 2]
    out = {
        "provenance": f"scripts/golden_audio.py, librosa {librosa.__version__}, numpy {np.__version__}",
        "stft_power": stft,
        "htk_mel": sparse_rows(librosa.filters.mel(sr=SR, n_fft=512, n_mels=80, fmin=0.0, fmax=8000.0,
                                                   htk=True, norm=None, dtype=np.float64)),
        "slaney_mel": sparse_rows(librosa.filters.mel(sr=SR, n_fft=2048, n_mels=128, dtype=np.float64)),
        "onset_bursts": onset(bursts()),
        "onset_modulated": onset(modulated()),
    }
    json.dump(out, sys.stdout, separators=(",", ":"))


if __name__ == "__main__":
    main()
