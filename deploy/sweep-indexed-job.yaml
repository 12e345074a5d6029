# A skyloop sweep as a Kubernetes Indexed Job: one pod per case, each running
#   skyloop test SUITE --index env --out /results
# with its index from JOB_COMPLETION_INDEX, which Kubernetes sets in every pod
# of an Indexed Job. When the Job completes, one more step (a pod, or a CI job
# that mounts the same volume) merges the folders:
#   skyloop report /results --junit /results/junit.xml --report /results/report
# Set `completions` to the count that `skyloop test SUITE --list | wc -l` gives.
#
# Untested here: this repository's tests run the same contract on Slurm
# (scripts/slurm-test). The image is one you build with the skyloop binary and
# the schedules in it; the volume must be shared by every pod (ReadWriteMany).
#
# Lockstep and simulate cases need nothing special and run as written. Realtime
# cases measure the machine, and need, on the node and in the pod spec:
# - exclusive cores: the kubelet's static CPU manager policy
#   (--cpu-manager-policy=static) and a Guaranteed pod (requests equal limits,
#   a whole number of CPUs), so the pod's CPUs are its own;
# - SCHED_FIFO: the SYS_NICE capability and an rtprio limit (the container
#   runtime's default ulimits, e.g. `rtprio=99` in containerd's or Docker's
#   config), since skyloop's nodes run at FIFO priorities 79 and 80;
# - locked memory: IPC_LOCK and a memlock limit of unlimited, for mlockall;
# - shared memory for iceoryx2: an emptyDir with medium Memory on /dev/shm.
# Set parallelism to the number of such nodes so that no two realtime cases
# share one.
apiVersion: batch/v1
kind: Job
metadata:
  name: skyloop-sweep
spec:
  completionMode: Indexed
  completions: 12
  parallelism: 4
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: case
          image: skyloop:latest
          command: ["skyloop", "test", "schedules/sweeps/slurm_lockstep.toml", "--index", "env", "--out", "/results"]
          resources:
            requests: { cpu: "2", memory: 1Gi }
            limits: { cpu: "2", memory: 1Gi }
          securityContext:
            capabilities:
              add: ["SYS_NICE", "IPC_LOCK"]
          volumeMounts:
            - { name: results, mountPath: /results }
            - { name: shm, mountPath: /dev/shm }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: skyloop-results }
        - name: shm
          emptyDir: { medium: Memory, sizeLimit: 256Mi }
