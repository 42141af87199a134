# The sweep as a Kubernetes Indexed Job: pod i runs shard i+1 of 16 (plant sweep --shard),
# into a volume the pods share. Kubernetes gives each pod its index only, so the count is
# written out twice: in completions and in the command. Then, once the Job is complete,
# merge on any pod or machine that mounts the volume:
#   plant sweep-merge --out /results/default /results/shard-*
# The image (a build of this repository's plant tool on its PATH) and the claim are yours.
apiVersion: batch/v1
kind: Job
metadata:
  name: plant-sweep
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: registry.example.com/plant:0.1.0
          command: ["sh", "-c"]
          args:
            - >-
              plant sweep --spec default --jobs 2
              --shard $((JOB_COMPLETION_INDEX + 1))/16
              --out /results/shard-$JOB_COMPLETION_INDEX
          resources:
            requests:
              cpu: "2"
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: plant-sweep-results
