set -x
cd /work/main
for v in hinge as_is; do
  extra="--set low_mean_l2=0 --set low_mean_l2_bound=0"; [ $v = hinge ] && extra="--set low_mean_l2=1e-3 --set low_mean_l2_bound=5"
  /tmp/venv/bin/piper-jax train --task hollow --variant flat --preset paper --seeds 3 --num-envs 32 \
    --total-steps 32000 --eval-every 32000 --eval-episodes 10 --checkpoint-every 1000000000 \
    $extra --out /tmp/probe/hollow_flat_seed3_$v --overwrite > /tmp/probe/$v.log 2>&1
done
echo ALLDONE
