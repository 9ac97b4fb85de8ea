# Workers: stateless, any number, on any node. Each registers itself with the coordinator
# through its Service (POST /v1/workers with PCO_REGISTER_TOKEN, repeated as a heartbeat
# every 5 s) under its pod IP, so the coordinator dispatches straight to the pod; a pod that stops heartbeating
# leaves the pool after --worker-expiry (15 s). Slots = CPUs: keep `--slots` equal to the
# CPU request and limit (a slot runs one evaluation on all cores / slots threads).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: pco-worker
  labels:
    app.kubernetes.io/name: pco
    app.kubernetes.io/component: worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: pco
      app.kubernetes.io/component: worker
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 25%
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: pco
        app.kubernetes.io/component: worker
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8081"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      # SIGTERM: no new requests, in-flight evaluations get up to 60 s
      # (--shutdown-timeout-s); one cut short is retried by the coordinator elsewhere.
      terminationGracePeriodSeconds: 75
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # Spread workers over nodes, so that losing a machine loses few of them.
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: pco
              app.kubernetes.io/component: worker
      containers:
        - name: worker
          image: pco-optimizer
          imagePullPolicy: IfNotPresent
          command: ["worker"]
          # $(POD_IP) is expanded by the kubelet from the env below (no shell). On an
          # IPv6-only cluster write http://[$(POD_IP)]:8081.
          args:
            - serve
            - --listen
            - 0.0.0.0:8081
            - --slots
            - "2"
            - --coordinator
            - http://pco-coordinator:8080
            - --advertise-url
            - http://$(POD_IP):8081
          env:
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
            # Guards this worker's /v1/*: the coordinator presents the bearer derived from it
            # for the --advertise-url above (its pod IP), which is what the worker accepts
            # (and the token itself, for operator tools).
            - name: PCO_WORKER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: pco-tokens
                  key: PCO_WORKER_TOKEN
            # Sent as the bearer token when registering with the coordinator. Never give a
            # worker PCO_TOKEN (the users' token: it reads and submits jobs).
            - name: PCO_REGISTER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: pco-tokens
                  key: PCO_REGISTER_TOKEN
            - name: RUST_LOG
              value: info
          ports:
            - name: http
              containerPort: 8081
              protocol: TCP
          # /healthz needs no token and answers while every slot is busy (simulations run
          # off the async threads).
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 5
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "2"
              # The prepared-column cache is bounded at 512 MiB (--cache-mb).
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
