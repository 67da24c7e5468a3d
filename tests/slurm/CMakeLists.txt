# The farm as a Slurm job array on a real local cluster (tests/slurm/cluster.sh starts munged,
# slurmctld and two slurmd on loopback, and stops them by PID). Skipped, with the reason printed,
# when not root or when Slurm's packages are missing; `ctest -L slurm` runs it alone.
add_test(NAME slurm.array COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm_test.sh $<TARGET_FILE:actionfarm>)
set_tests_properties(slurm.array PROPERTIES LABELS slurm SKIP_RETURN_CODE 77 RUN_SERIAL TRUE
                                            TIMEOUT 900)
