"""``manduca synth KIND --out FILE``: write a synthetic rewards file.

The instances the tests and ``make bench`` run on, as files a lab can feed to
``manduca optimize`` (or ``gait --rewards``) to try the optimiser at a size its own
robot does not have yet:

* ``random``: seeded integer matrices in [LOW, HIGH] (default [-10, 10]), the bench's
  hard case where the best circuits are (near) Hamiltonian; ``--mechanisms 4/5/6``
  give the bench's K = 16/32/64 for the same ``--seed``;
* ``limbs``: a seeded M-limb robot with some structure (inching-like gaits);
* ``paper``: the paper's Table I for one tendon shape.

None of this is measured motion: the file's ``meta.source`` says ``synthetic ...`` or
``paper Table I``.
"""

from __future__ import annotations

import argparse

from host.cli.common import check_output_file, check_seed
from host.errors import UsageError
from host.rewards import Rewards, save
from host.synthetic import PAPER_TABLE_I, limb_rewards, paper_rewards, random_rewards

KINDS = ("random", "limbs", "paper")
MAX_K = 256  # states; a K = 256 file is 3 x 65,536 entries, beyond what the solvers solve

EPILOG = """\
examples:
  manduca synth random --mechanisms 5 --seed 0 --out k32.json    # the bench's K = 32, seed 0
  manduca optimize k32.json --top 5                              # exact (branch and bound)
  manduca synth random --mechanisms 6 --seed 3 --std --durations --out k64.json
  manduca synth limbs --mechanisms 3 --seed 1 --out three-limbs.json
  manduca synth limbs --mechanisms 2 --behaviours 3 --out two-limbs-p3.json
  manduca synth paper --shape simple-s --out table1.json
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="write a synthetic rewards file (the bench's instances, "
                       "an M-limb robot, the paper's Table I)",
                       description="Write a seeded synthetic manduca.rewards/1 file, to try "
                       "`manduca optimize` at any size (K = P^M states) without a robot.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=KINDS, metavar="KIND",
                   help="random (integer matrices, the bench's hard case), limbs (an "
                   "M-limb robot with inching-like gaits) or paper (Table I)")
    p.add_argument("--out", "-o", required=True, metavar="FILE", help="the file to write")
    p.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    p.add_argument("--mechanisms", "-M", type=int, default=None, metavar="M",
                   help="friction mechanisms M (default 2 for random, 3 for limbs)")
    p.add_argument("--behaviours", "-P", type=int, default=2, metavar="P",
                   help="behaviours per mechanism (default 2); K = P^M states")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    g = p.add_argument_group("random")
    g.add_argument("--range", default="-10,10", metavar="LOW,HIGH",
                   help="entries drawn from LOW..HIGH (default -10,10)")
    g.add_argument("--real", action="store_true",
                   help="uniform real entries instead of integers")
    g.add_argument("--std", action="store_true",
                   help="add a learned-looking std (0.5-3) and n = 20 (for --risk, --max-std)")
    g.add_argument("--durations", action="store_true",
                   help="add transition times 0.1-0.6 s (for --per-second)")
    g = p.add_argument_group("limbs")
    g.add_argument("--noise", type=float, default=1.0,
                   help="std of the noise added to each entry (default 1.0)")
    g = p.add_argument_group("paper")
    g.add_argument("--shape", default=None, choices=list(PAPER_TABLE_I),
                   help="tendon shape of Table I (default i-shape)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = check_output_file(args.out, "--out")
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists", "add --force to overwrite it, or choose another name")
    check_seed(args.seed)
    rewards = build(args)
    try:
        save(rewards, out)
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror or e}",
                         "check the path and your permissions") from None
    print(f"wrote {out}: K = {rewards.K} states (M = {rewards.mechanisms}, "
          f"P = {rewards.behaviours}), {rewards.meta.get('source', 'synthetic')}")
    return 0


def build(args: argparse.Namespace) -> Rewards:
    """The rewards object the options describe, or a UsageError naming the bad option."""
    _only(args, args.kind)
    if args.kind == "paper":
        return paper_rewards(args.shape or "i-shape")
    m = args.mechanisms if args.mechanisms is not None else (2 if args.kind == "random" else 3)
    p = args.behaviours
    if not 1 <= m <= 16:
        raise UsageError(f"--mechanisms {m} is out of range", "use 1..16 (K = P^M states)")
    if not 2 <= p <= 10:
        raise UsageError(f"--behaviours {p} is out of range", "use 2..10")
    if p**m > MAX_K:
        raise UsageError(f"{p}^{m} = {p**m} states is more than {MAX_K}",
                         "use fewer mechanisms or behaviours")
    if p**m < 2:
        raise UsageError("one state has no transition", "use at least 2 mechanisms or behaviours")
    if args.kind == "limbs":
        if not 0 <= args.noise < 1e6:
            raise UsageError(f"--noise {args.noise:g} must be a std >= 0 (below 1e6)",
                             "e.g. --noise 1")
        return limb_rewards(m, p, seed=args.seed, noise=args.noise)
    low, high = _range(args.range)
    return random_rewards(m, p, seed=args.seed, low=low, high=high, integer=not args.real,
                          with_std=args.std, with_durations=args.durations)


def _range(text: str) -> tuple[int, int]:
    try:
        low, high = (int(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--range {text!r} is not LOW,HIGH", "e.g. --range=-10,10") from None
    if low > high:
        raise UsageError(f"--range {text}: LOW is above HIGH", "e.g. --range=-10,10")
    if max(abs(low), abs(high)) > 10**6:
        raise UsageError(f"--range {text} is too wide", "keep |LOW|, |HIGH| <= 1000000")
    return low, high


# options that only one kind reads, and their defaults
_KIND_OPTIONS = {
    "random": {"range": "-10,10", "real": False, "std": False, "durations": False},
    "limbs": {"noise": 1.0},
    "paper": {"shape": None},
}


def _only(args: argparse.Namespace, kind: str) -> None:
    """Refuse an option the kind would silently ignore."""
    for other, opts in _KIND_OPTIONS.items():
        if other == kind:
            continue
        for name, default in opts.items():
            if getattr(args, name) != default:
                raise UsageError(f"--{name} is for `synth {other}`, not `synth {kind}`",
                                 f"drop --{name}, or run `manduca synth {other}`")
    if kind == "paper" and (args.mechanisms is not None or args.behaviours != 2
                            or args.seed != 0):
        raise UsageError("Table I is the paper's 2-mechanism robot; it takes no "
                         "--mechanisms, --behaviours or --seed", "drop them, or use "
                         "`manduca synth limbs`")
