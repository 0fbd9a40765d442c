# A large build spread over the cluster as three Jobs (apart from ../, so that `kubectl apply
# -f deploy/k8s/` starts no build) on one shared work volume (the same
# three steps `cas-server build` runs locally; the archive equals a one-shot build's bytes):
#   1. cas-build-plan: imports the scan, splits the top of the tree and writes one partition
#      per subtree job to /work; its log ends with the number of subtree jobs, N.
#   2. cas-build-subtrees: an Indexed Job; set `completions` to N before applying it. Each
#      pod builds subtree $JOB_COMPLETION_INDEX; a failed index is retried alone.
#   3. cas-build-assemble: joins the subtrees into /models/scan.cas (served by the
#      Deployment from the same `cas-models` claim).
# Apply them in order, each once the one before has completed (`kubectl wait
# --for=condition=complete job/NAME`).
# Needs: a ReadWriteMany PersistentVolumeClaim `cas-build-work` (about 40 bytes per input
# point), `cas-scans` holding the input (here scan.laz), and `cas-models` writable.
apiVersion: batch/v1
kind: Job
metadata:
  name: cas-build-plan
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: plan
          image: cas-server:latest
          command: ["cas-server"]
          args: ["build", "/scans/scan.laz", "--plan", "--work-dir=/work", "--subtree-points=4194304"]
          volumeMounts:
            - { name: scans, mountPath: /scans, readOnly: true }
            - { name: work, mountPath: /work }
          resources:
            requests: { cpu: "2", memory: "8Gi" }
      volumes:
        - name: scans
          persistentVolumeClaim: { claimName: cas-scans }
        - name: work
          persistentVolumeClaim: { claimName: cas-build-work }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: cas-build-subtrees
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: subtree
          image: cas-server:latest
          command: ["cas-server"]
          args: ["build", "--work-dir=/work", "--subtree=$(JOB_COMPLETION_INDEX)"]
          volumeMounts:
            - { name: work, mountPath: /work }
          resources:
            requests: { cpu: "2", memory: "2Gi" }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: cas-build-work }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: cas-build-assemble
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: assemble
          image: cas-server:latest
          command: ["cas-server"]
          args: ["build", "--work-dir=/work", "--assemble", "--output=/models/scan.cas"]
          volumeMounts:
            - { name: work, mountPath: /work }
            - { name: models, mountPath: /models }
          resources:
            requests: { cpu: "2", memory: "8Gi" }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: cas-build-work }
        - name: models
          persistentVolumeClaim: { claimName: cas-models }
