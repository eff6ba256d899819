"""Update throughput of the RL frameworks on a trivial env (Pendulum-v1), one thread each (docs/rl.md).

Run in a venv with the framework installed::

    python benchmarks/rl_frameworks.py sb3 sac 64,64 600     # stable-baselines3 (torch)
    python benchmarks/rl_frameworks.py sbx ppo 64,64 4096    # SBX (JAX)

Prints one JSON line: steps/s of ``learn`` after a warm-up (which includes JAX's compilation).
"""

import json
import os
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import gymnasium as gym  # noqa: E402


def main(which: str, algo: str, net: str, steps: str) -> dict:
    if which == "sb3":
        import stable_baselines3 as lib
        import torch

        torch.set_num_threads(1)
    else:
        import sbx as lib
    Algo = getattr(lib, algo.upper())
    kw = dict(learning_starts=500, batch_size=256) if algo == "sac" else dict(n_steps=1024, batch_size=64)
    model = Algo("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [int(x) for x in net.split(",")]},
                 seed=0, verbose=0, **kw)  # fmt: skip
    model.learn(600 if algo == "sac" else 1024)  # warm-up (compilation)
    t = time.perf_counter()
    model.learn(int(steps), reset_num_timesteps=False)
    return {"framework": which, "algo": algo, "net": net, "steps": int(steps),
            "steps_per_s": int(steps) / (time.perf_counter() - t)}  # fmt: skip


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:5])))
