"""Per-sample latency of one new TCN estimate per new IMU sample, on ONE thread, three ways:

  (i)   torch eager, windowed: forward over the last receptive-field samples, keep the last output;
  (ii)  ONNX windowed: the same window through ``tcn_windowed.onnx`` (onnxruntime);
  (iii) ONNX streaming: ``TcnOnnxEstimator.step`` (``tcn_step_ring.onnx``), one call per new sample;
  plus (iv) the portable packed-state step graph (``tcn_step.onnx``), for reference;
  and C. the cost of the estimator base class's input guard (plausible values, time stamps, warm-up:
  :class:`hipkin_core.stream_guard.StreamGuard`) on (iii): ``step(values, time=t)`` as the real-time
  loop calls it, against the same ring step without the guard (the estimator's own ``step``), and
  ``stream_status()`` (the loop reads it per tick), interleaved sample by sample.

Default network (32 channels, k = 7, 5 levels, receptive field 373) with random weights — latency does
not depend on training; pass ``--model FILE`` to time a trained TCN model file instead. The methods are
interleaved sample by sample (so machine noise hits all alike) on a simulated walking session, with
the garbage collector off while timing; each timing covers what that method does per new sample
(building the window where it needs one, copying the sample in and the estimate out).

    python benchmarks/streaming.py [--samples 2000] [--model model.pt]
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import machine_line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000, help="timed samples (after one warm-up window)")
    parser.add_argument("--model", type=Path, default=None, help="a trained TCN model file (default: random weights)")
    args = parser.parse_args()

    import onnxruntime
    import torch

    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)

    from hipkin_plugins.estimators.onnx_export import export_tcn
    from hipkin_plugins.estimators.onnx_verify import simulated_recording
    from hipkin_plugins.estimators.tcn.estimator import TcnEstimator
    from hipkin_plugins.estimators.tcn_onnx import TcnOnnxEstimator, open_session
    from hipkin_plugins.estimators.testing import random_weights_estimator

    print(machine_line())
    print(
        f"numpy {np.__version__}, torch {torch.__version__} ({torch.get_num_threads()} thread), "
        f"onnxruntime {onnxruntime.__version__} (1 intra-op / 1 inter-op thread, sequential, all optimisations)"
    )
    estimator = TcnEstimator.load(args.model) if args.model else random_weights_estimator(seed=0)
    config = estimator.model_config
    rf = estimator.receptive_field
    print(
        f"model: {'trained ' + str(args.model) if args.model else 'random weights'}; {config.channels} channels, "
        f"k={config.kernel_size}, {config.levels} levels, dilations {list(config.dilations)}, receptive field {rf}"
    )

    with tempfile.TemporaryDirectory() as folder:
        exported = export_tcn(estimator, Path(folder) / "export")
        print(
            f"export verified: max |ONNX - torch| = {exported.max_abs_diff_deg:.2e} deg over "
            f"{', '.join(exported.verification['cases'])} (every sample, cold start)"
        )
        streaming = TcnOnnxEstimator(exported.folder)
        streaming.reset()
        packed = streaming.packed_runner()
        windowed = open_session(exported.windowed)

        recording = simulated_recording(estimator, seconds=(args.samples + rf) / estimator.rate_hz + 2, seed=3)
        rows = recording.select(estimator.input_channels).values[: args.samples + rf]
        rows32 = np.ascontiguousarray(rows, dtype=np.float32)
        n_in = rows.shape[1]
        window = np.zeros((1, n_in, rf), np.float32)  # the ONNX window, rebuilt per sample
        window_t = torch.zeros(1, n_in, rf)  # the torch window
        network = estimator.network_.eval()

        def window_torch(i: int) -> np.ndarray:
            window_t[0].copy_(torch.from_numpy(rows32[i - rf + 1 : i + 1].T))
            return network(window_t)[0, :, -1].numpy().astype(np.float64)

        def window_onnx(i: int) -> np.ndarray:
            np.copyto(window[0], rows32[i - rf + 1 : i + 1].T)
            return windowed.run(["y"], {"x": window})[0][0, :, -1].astype(np.float64)

        methods = {
            "torch": window_torch,
            "windowed": window_onnx,
            "streaming": lambda i: streaming.step(rows[i]),
            "packed": lambda i: packed.step(rows[i]),
        }
        clock = time.perf_counter_ns

        # A. each method alone: blocks of consecutive calls (warm caches, as when it is the only thing the
        #    loop runs), blocks alternating in rounds so that machine noise reaches every method alike.
        alone = {name: [] for name in methods}
        blocks = {
            "torch": max(1, args.samples // 40),
            "windowed": max(1, args.samples // 10),
            "streaming": args.samples,
            "packed": args.samples,
        }
        rounds = 10
        cursor = {name: rf - 1 for name in methods}
        gc.collect()
        gc.disable()
        try:
            with torch.inference_mode():
                for _ in range(20):  # warm-up calls, untimed
                    window_torch(rf - 1), window_onnx(rf - 1)
                for row in rows[: rf - 1]:  # bring both streams to a full receptive field, untimed
                    streaming.step(row), packed.step(row)
                for _ in range(rounds):
                    for name, method in methods.items():
                        for _ in range(blocks[name] // rounds or 1):
                            i = cursor[name]
                            start = clock()
                            method(i)
                            alone[name].append(clock() - start)
                            cursor[name] = i + 1  # never past the end: no block is longer than --samples

                # B. interleaved sample by sample: every method runs right after the others (cold caches),
                #    and all four must give the same estimate.
                streaming.reset()
                packed.reset()
                for row in rows[: rf - 1]:
                    streaming.step(row), packed.step(row)
                interleaved = {name: [] for name in methods}
                outputs = {name: [] for name in methods}
                for i in range(rf - 1, len(rows)):
                    for name, method in methods.items():
                        start = clock()
                        value = method(i)
                        interleaved[name].append(clock() - start)
                        outputs[name].append(value)
                # C. the input guard on the ring step, interleaved: guarded (with time=) vs the estimator's own
                #    step (the base class's wrapper keeps it as __wrapped__), and stream_status().
                raw_step = type(streaming).step.__wrapped__
                times = recording.times[: len(rows)]
                guard_methods = {
                    "guarded": lambda i: streaming.step(rows[i], time=times[i]),
                    "raw": lambda i: raw_step(streaming, rows[i]),
                    "status": lambda i: streaming.stream_status(),
                }
                guard_times: dict[str, list[int]] = {name: [] for name in guard_methods}
                for _ in range(2):  # the same samples twice: both kinds of step see the same states
                    streaming.reset()
                    for i in range(len(rows)):
                        for name, method in guard_methods.items():
                            start = clock()
                            method(i)
                            guard_times[name].append(clock() - start)
        finally:
            gc.enable()

    labels = {
        "torch": "(i)   torch eager, windowed (last 373 samples)".replace("373", str(rf)),
        "windowed": f"(ii)  ONNX windowed ({rf} samples)",
        "streaming": "(iii) ONNX streaming step (ring, TcnOnnxEstimator.step)",
        "packed": "(iv)  ONNX streaming step (packed state, tcn_step.onnx)",
    }

    def table(title: str, times: dict[str, list[int]]) -> tuple[dict[str, float], dict[str, float]]:
        p50 = {name: float(np.percentile(values, 50)) / 1e3 for name, values in times.items()}
        p99 = {name: float(np.percentile(values, 99)) / 1e3 for name, values in times.items()}
        print(
            f"\n{title}, microseconds per new sample (calls timed: "
            f"{', '.join(f'{name} {len(values)}' for name, values in times.items())}):"
        )
        print(f"| {'method':<56} | {'p50':>9} | {'p99':>9} | {'p50 / streaming':>15} |")
        print(f"|{'-' * 58}|{'-' * 11}|{'-' * 11}|{'-' * 17}|")
        for name in times:
            print(
                f"| {labels[name]:<56} | {p50[name]:9.1f} | {p99[name]:9.1f} | {p50[name] / p50['streaming']:14.1f}x |"
            )
        print(
            f"ratios (p50): torch windowed / ONNX windowed = {p50['torch'] / p50['windowed']:.1f}; "
            f"ONNX windowed / ring step = {p50['windowed'] / p50['streaming']:.1f}; "
            f"ONNX windowed / packed step = {p50['windowed'] / p50['packed']:.1f}; "
            f"packed step / ring step = {p50['packed'] / p50['streaming']:.2f}"
        )
        return p50, p99

    p50, p99 = table("A. each method alone (consecutive calls, warm caches)", alone)
    cold50, cold99 = table(
        "B. interleaved sample by sample (each call after the other methods: cold caches)", interleaved
    )
    reference = np.array(outputs["torch"])
    agreement = ", ".join(
        f"{name} {np.abs(np.array(outputs[name]) - reference).max():.1e}"
        for name in ("windowed", "streaming", "packed")
    )
    print(f"\nB: max |difference| from (i) over {len(reference)} samples (deg): {agreement}")
    print(
        f"real-time budget at {estimator.rate_hz:g} Hz: {1e6 / estimator.rate_hz:.0f} us per sample; streaming p99 "
        f"uses {100 * p99['streaming'] * estimator.rate_hz / 1e6:.2f} % of it"
    )
    g50 = {name: float(np.percentile(values, 50)) / 1e3 for name, values in guard_times.items()}
    g99 = {name: float(np.percentile(values, 99)) / 1e3 for name, values in guard_times.items()}
    print(
        f"\nC. the input guard on (iii), interleaved, {len(guard_times['raw'])} calls each, microseconds: "
        f"step(values, time=t) p50 {g50['guarded']:.1f} / p99 {g99['guarded']:.1f}; without the guard "
        f"p50 {g50['raw']:.1f} / p99 {g99['raw']:.1f}; the guard adds {g50['guarded'] - g50['raw']:.1f} us p50 "
        f"({100 * (g50['guarded'] / g50['raw'] - 1):.0f} %); stream_status() p50 {g50['status']:.1f} / "
        f"p99 {g99['status']:.1f}"
    )
    print(f"cold-cache speedup (B) streaming vs windowed: {cold50['windowed'] / cold50['streaming']:.1f}")
    print(f"speedup streaming vs windowed: {p50['windowed'] / p50['streaming']:.1f}")


if __name__ == "__main__":
    main()
