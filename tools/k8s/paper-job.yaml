# A `uwhunt paper` grid as a Kubernetes Indexed Job: pod K runs unit K of the plan
# (`uwhunt paper run` reads the index from JOB_COMPLETION_INDEX, which an Indexed Job sets).
#
#   1. Plan on the shared volume and read the number of units N:
#        uwhunt paper plan --out /data/grid --seeds 10        # prints N
#   2. Set spec.completions to N (and the image and the claim below), then
#        kubectl apply -f tools/k8s/paper-job.yaml
#      A failed index is retried on its own (backoffLimitPerIndex); a unit already complete
#      exits at once, and a pod killed half-way leaves nothing under its unit's final name.
#   3. When the Job has completed (kubectl wait --for=condition=complete job/uwhunt-paper):
#        uwhunt paper report --out /data/grid
#      which names any missing or bad unit (exit 2) and otherwise writes the report.
apiVersion: batch/v1
kind: Job
metadata:
  name: uwhunt-paper
  labels:
    app.kubernetes.io/name: uwhunt
    app.kubernetes.io/component: paper-unit
spec:
  completionMode: Indexed
  # The number of units in plan.json (`uwhunt paper plan` prints it).
  completions: 24
  parallelism: 8
  backoffLimitPerIndex: 2
  maxFailedIndexes: 4
  template:
    metadata:
      labels:
        app.kubernetes.io/name: uwhunt
        app.kubernetes.io/component: paper-unit
    spec:
      restartPolicy: Never
      containers:
        - name: unit
          # An image with the uwhunt binary on PATH (build it from this repository).
          image: uwhunt:latest
          command: ["uwhunt", "paper", "run", "--out", "/data/grid"]
          env:
            # The digest `uwhunt paper plan --json` prints: a pod refuses to run a unit of a
            # plan replaced after the Job was created. Empty: no check.
            - name: UWHUNT_PLAN_DIGEST
              value: ""
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "1"
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            # A ReadWriteMany claim every pod (and the report) mounts.
            claimName: uwhunt-data
