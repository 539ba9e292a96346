# evofarm on Kubernetes: a router (Deployment + Service), the server (StatefulSet with a
# persistent volume for its run directory) and workers (a Deployment you scale).
#   kubectl apply -f deploy/kubernetes/evofarm.yaml
#   kubectl scale deployment/evofarm-worker --replicas=20
# The image is built from deploy/container/Containerfile and pushed where the cluster can pull it.
apiVersion: v1
kind: Namespace
metadata:
  name: evofarm
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: evofarm-router
  namespace: evofarm
spec:
  replicas: 1
  selector:
    matchLabels: {app: evofarm-router}
  template:
    metadata:
      labels: {app: evofarm-router}
    spec:
      containers:
        - name: router
          image: evofarm:latest
          args: ["router", "--listen", "tcp/0.0.0.0:7447"]
          ports:
            - containerPort: 7447
          resources:
            requests: {cpu: "500m", memory: 256Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: evofarm-router
  namespace: evofarm
spec:
  selector: {app: evofarm-router}
  ports:
    - name: zenoh
      port: 7447
      targetPort: 7447
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: evofarm-server
  namespace: evofarm
spec:
  serviceName: evofarm-server
  replicas: 1  # one server per run
  selector:
    matchLabels: {app: evofarm-server}
  template:
    metadata:
      labels: {app: evofarm-server}
    spec:
      terminationGracePeriodSeconds: 30  # SIGTERM: final checkpoint, then exit
      securityContext: {fsGroup: 1000}
      containers:
        - name: server
          image: evofarm:latest
          # A new run on the first start; after a restart the same command resumes it.
          args: ["server", "darwin-e16", "--run-dir", "/runs/lab", "--farm", "lab",
                 "--connect", "tcp/evofarm-router:7447"]
          volumeMounts:
            - name: runs
              mountPath: /runs
          resources:
            requests: {cpu: "1", memory: 512Mi}
  volumeClaimTemplates:
    - metadata:
        name: runs
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 5Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: evofarm-worker
  namespace: evofarm
spec:
  replicas: 4
  selector:
    matchLabels: {app: evofarm-worker}
  template:
    metadata:
      labels: {app: evofarm-worker}
    spec:
      terminationGracePeriodSeconds: 20  # SIGTERM: the current task is handed back
      containers:
        - name: worker
          image: evofarm:latest
          args: ["worker", "--procs", "1", "--connect", "tcp/evofarm-router:7447"]
          resources:
            requests: {cpu: "1", memory: 384Mi}
            limits: {cpu: "1", memory: 768Mi}
