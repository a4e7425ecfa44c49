#!/usr/bin/env python3
"""Peer check of demcal's particle filter against GrainLearning 2.0.5 (by hand, not in CI).

Set-up: GrainLearning's linear-regression tutorial
(tutorials/simple_regression/linear_regression/python_linear_regression_solve.py):
y = a x + b on x = 0..99, observed y = 0.2 x + 5, a in [0.001, 1], b in [0.001, 10],
20 Halton samples, ess_target 0.3, sigma_tol 0.01, Gaussian-mixture resampling with
slice sampling, 10 iterations (fewer if GrainLearning's stopping rule fires).

For every iteration GrainLearning runs, this script records its samples, simulated histories,
the sigma it settled on (GrainLearning filters with max(sigma, sigma_tol)) and its posterior
weights after every step. demcal is then fed the same samples, histories and sigma with its
`NoiseModel::GrainLearning` covariance (sigma * diag(w~_j y_j(t)^2), inverse observation
weights normalised to determinant 1), and the weights are compared step by step. demcal's own
Halton ensemble is compared with GrainLearning's first one as well.

Usage, from the repository root, in an environment with `pip install grainlearning==2.0.5`:
    python tests/peers/grainlearning_check.py
Exit status 0 if every weight agrees to 1e-10 and the Halton ensembles to 1e-12 (relative).
"""
import json
import os
import subprocess
import sys
import tempfile
from importlib.metadata import version

import numpy as np
from grainlearning import BayesianCalibration

WEIGHT_TOL = 1e-10
SAMPLE_TOL = 1e-12

x_obs = np.arange(100)
y_obs = 0.2 * x_obs + 5.0


def linear(x, params):
    return params[0] * x + params[1]


def run_sim(calib):
    data = []
    for params in calib.system.param_data:
        data.append(np.array(linear(calib.system.ctrl_data, params), ndmin=2))
    calib.system.set_sim_data(data)


def grainlearning_iterations(num_iter=10):
    calib = BayesianCalibration.from_dict(
        {
            "num_iter": num_iter,
            "callback": run_sim,
            "system": {
                "param_min": [0.001, 0.001],
                "param_max": [1, 10],
                "param_names": ["a", "b"],
                "num_samples": 20,
                "obs_names": ["f"],
                "ctrl_name": "u",
                "obs_data": y_obs,
                "ctrl_data": x_obs,
                "sim_name": "linear",
                "sigma_tol": 0.01,
            },
            "inference": {
                "Bayes_filter": {"ess_target": 0.3},
                "sampling": {
                    "max_num_components": 1,
                    "n_init": 1,
                    "random_state": 0,
                    "slice_sampling": True,
                },
                "initial_sampling": "halton",
            },
            "save_fig": -1,
        }
    )
    system = calib.system
    iterations = []
    for _ in range(num_iter):
        stop = calib.run_one_iteration()
        # sigma_max is a 1-element array after the optimisation
        sigma_used = max(float(np.ravel(system.sigma_max)[0]), system.sigma_tol)
        iterations.append(
            {
                "params": np.array(system.param_data).tolist(),
                # GrainLearning: (samples, obs, steps) -> demcal: samples x steps x obs
                "sim": np.transpose(system.sim_data, (0, 2, 1)).tolist(),
                "sigma": float(sigma_used),
                "posteriors": np.array(calib.inference.Bayes_filter.posteriors).tolist(),
                "ess": float(calib.inference.Bayes_filter.ess[-1, 0]),
            }
        )
        if stop:
            break
    case = {
        "param_min": list(map(float, system.param_min)),
        "param_max": list(map(float, system.param_max)),
        "num_samples": 20,
        "inv_obs_weight": list(map(float, system.inv_obs_weight)),
        "scale_cov_with_max": bool(calib.inference.Bayes_filter.scale_cov_with_max),
        "obs": np.array(system.obs_data).T.tolist(),
        "iterations": iterations,
    }
    return case


def main():
    print(f"grainlearning {version('grainlearning')}, numpy {np.__version__}")
    if version("grainlearning") != "2.0.5":
        print("warning: the reference numbers were checked with grainlearning 2.0.5")
    case = grainlearning_iterations()
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    with tempfile.TemporaryDirectory() as tmp:
        case_path = os.path.join(tmp, "case.json")
        out_path = os.path.join(tmp, "out.json")
        with open(case_path, "w") as f:
            json.dump(case, f)
        env = dict(os.environ, DEMCAL_PEER_CASE=case_path, DEMCAL_PEER_OUT=out_path)
        subprocess.run(
            ["cargo", "test", "--quiet", "--test", "peers", "--", "--ignored"],
            cwd=root, env=env, check=True,
        )
        with open(out_path) as f:
            out = json.load(f)

    ok = True
    gl0 = np.array(case["iterations"][0]["params"])
    ours = np.array(out["halton_params"])
    rel = np.max(np.abs(gl0 - ours) / np.maximum(np.abs(gl0), 1e-300))
    print(f"Halton ensemble (20 x 2) vs GrainLearning iteration 0: max relative difference {rel:.3e}")
    ok &= bool(rel < SAMPLE_TOL)

    worst = 0.0
    for i, (it, w) in enumerate(zip(case["iterations"], out["weights"])):
        gl = np.array(it["posteriors"])  # steps x samples
        dm = np.array(w)
        diff = float(np.max(np.abs(gl - dm)))
        worst = max(worst, diff)
        print(
            f"iteration {i}: sigma {it['sigma']:.6g}, {gl.shape[1]} samples, {gl.shape[0]} steps: "
            f"max |w_demcal - w_GL| = {diff:.3e}; final ESS/N GL {it['ess']:.6f} demcal "
            f"{out['ess_fraction'][i]:.6f}; demcal ln evidence {out['log_evidence'][i]:.6f}"
        )
    print(f"max weight difference over all iterations and steps: {worst:.3e} (tolerance {WEIGHT_TOL:g})")
    ok &= worst < WEIGHT_TOL
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
