"""Running a grid: one run or a pack of seeds into its folder, over processes or a shared storage."""
