# Teaching sessions, one per robot. Every learner pod shares one Redis key prefix: a pod
# drives the sessions whose robots it holds a lease on (renewed every few seconds), takes up
# those of a pod that went (its leases run out), and passes a call about a session another pod
# drives to that pod's IP (LING_LEARNER_ADVERTISED_ADDRESS), checking the pod's certificate for
# the name "learner" (docs/learner-service.md, Many learners, one store). So the learners are a
# Deployment behind one Service, scaled by the autoscaler below on the sessions each pod drives.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: learner
spec:
  # no replicas: the autoscaler below owns them (an apply that set them would undo its work)
  selector:
    matchLabels:
      app.kubernetes.io/name: learner
  template:
    metadata:
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9453"
        prometheus.io/path: /metrics
      labels:
        app.kubernetes.io/name: learner
    spec:
      # SIGTERM: its sessions' last turns and leases given up (10 s at most), then gRPC's grace
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: learner
          image: ling/learner
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: ling-bus
            - configMapRef:
                name: ling-token
            - configMapRef:
                name: ling-fleet
          env:
            - name: LING_REDIS_URL
              value: redis://redis:6379/0
            - name: LING_LEARNER_REDIS_PREFIX
              value: ling:learner
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
            # an IPv4 pod IP; a cluster on IPv6 sets "[$(POD_IP)]:50053" in its overlay
            - name: LING_LEARNER_ADVERTISED_ADDRESS
              value: $(POD_IP):50053
            - name: LING_TRANSLATOR_ADDRESS
              value: translator:50051
            - name: LING_KNOWLEDGE_ADDRESS
              value: knowledge:50052
            - name: LING_METRICS_ADDRESS
              value: "0.0.0.0:9453"
          ports:
            - name: grpc
              containerPort: 50053
            - name: metrics
              containerPort: 9453
          volumeMounts:
            - name: var
              mountPath: /srv/ling/var
            - name: tmp
              mountPath: /tmp
            - name: tls
              mountPath: /etc/ling/tls
              readOnly: true
            - name: token
              mountPath: /etc/ling/token
              readOnly: true
          readinessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=learner, python, -m, ling.healthcheck, grpc, "127.0.0.1:50053", --timeout, "5"]
            periodSeconds: 10
            timeoutSeconds: 10
          livenessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=learner, python, -m, ling.healthcheck, grpc, "127.0.0.1:50053", --timeout, "5"]
            initialDelaySeconds: 10
            periodSeconds: 20
            timeoutSeconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: var
          emptyDir: {}
        - name: tmp
          emptyDir: {}
        # ca.crt, tls.crt, tls.key of the Certificate learner (certificates.yaml), owned by
        # the pod's fsGroup and readable by it alone.
        - name: tls
          secret:
            secretName: learner-tls
            defaultMode: 0440
        - name: token
          secret:
            secretName: ling-token-key
            defaultMode: 0440
            items:
              - key: token.pub
                path: token.pub
---
apiVersion: v1
kind: Service
metadata:
  name: learner
spec:
  selector:
    app.kubernetes.io/name: learner
  ports:
    - name: grpc
      port: 50053
      targetPort: grpc
---
# More pods while they drive more than 200 sessions each on average (the learner's gauge
# learner_sessions{status="running"}, served to the metrics API by prometheus-adapter: its rule
# is in deploy/README.md); fewer, slowly, when they drive fewer. A pod that goes gives its
# leases up (or they run out), and the others take its sessions up.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: learner
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: learner
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Pods
      pods:
        metric:
          name: learner_sessions
          selector:
            matchLabels:
              status: running
        target:
          type: AverageValue
          averageValue: "200"
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
