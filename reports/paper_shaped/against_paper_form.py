"""against_paper_form.md: each learner under reward: shaped (this folder) against the same learner under
reward: paper (reports/paper/packed), from the pairwise `sb3-pcdqn compare` tables named on the command line.

    for v in d3qn_per pcdqn dqn ddqn dueling per sb3_dqn qrdqn; do
      sb3-pcdqn compare reports/paper/packed:$v reports/paper_shaped:$v --out runs/pair_$v.csv > /dev/null
    done
    python reports/paper_shaped/against_paper_form.py runs/pair_*.csv > reports/paper_shaped/against_paper_form.md
"""

import sys

import pandas as pd

print("| learner | reward: paper, final success mean [95% t CI] | reward: shaped | shaped - paper [95% bootstrap CI] "
      "| p (Mann-Whitney) |")
print("|---|---|---|---|---|")
for path in sys.argv[1:]:
    paper, shaped = pd.read_csv(path).itertuples()
    learner = shaped.cell.split(":")[1]

    def interval(row) -> str:
        return (f"{100 * row.final_success_mean:.1f} [{100 * row.final_success_mean_ci_low:.1f}, "
                f"{100 * row.final_success_mean_ci_high:.1f}]")

    print(f"| {learner} | {interval(paper)} | {interval(shaped)} | {100 * shaped.diff_mean:+.1f} "
          f"[{100 * shaped.diff_mean_ci_low:+.1f}, {100 * shaped.diff_mean_ci_high:+.1f}] | {shaped.p_value:.2g} |")
