# Teaching sessions, one per robot. A learner checkpoints every session to Redis after every
# step and feedback, and at start resumes every session its store marks active. So learners
# are shards: each pod has a store of its own, the key prefix LING_LEARNER_REDIS_PREFIX = its
# pod name (learner-0, learner-1, ...), and a StatefulSet never runs two pods of one name at
# once. A pod that goes is replaced under the same name and resumes its robots' sessions from
# the checkpoints. Robots are sharded by id: an operator (or a gateway) sends a robot's calls
# to learner-N.learner:50053, N fixed per robot; the Service `learner` alone is right for one
# replica. See deploy/README.md.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: learner
spec:
  serviceName: learner
  replicas: 1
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
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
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
  # Headless: learner-0.learner, learner-1.learner, ... reach one shard each.
  clusterIP: None
  selector:
    app.kubernetes.io/name: learner
  ports:
    - name: grpc
      port: 50053
      targetPort: grpc
