# Simulated Kuris, one StatefulSet of one pod per robot: each robot is an identity of its own
# (its Certificate in certificates.yaml, its rules in the router's access control), and a pod
# can mount only the Secret its template names, so robots are listed one by one, as the router's
# roster lists them (kuri-1, kuri-2); a StatefulSet of one never runs two pods of one robot at
# once. Robots speak Zenoh only, so no Service routes to them: the headless Service kuri at the
# end is only the StatefulSets' governing Service (their serviceName), with no ports. Health: the
# robot's liveliness token on the bus, looked for as the robot itself (LING_PROBE_IDENTITY: the
# router lets a robot look for its own token only). Another robot: a Certificate, a StatefulSet,
# and the router's roster.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: kuri-1
spec:
  serviceName: kuri
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: robot-adapter
      app.kubernetes.io/instance: kuri-1
  template:
    metadata:
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9461"
        prometheus.io/path: /metrics
      labels:
        app.kubernetes.io/name: robot-adapter
        app.kubernetes.io/instance: kuri-1
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: robot-adapter
          image: ling/robot-adapter
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: ling-bus
            - configMapRef:
                name: ling-fleet  # the learner's fleet: it teaches only its own robots
          env:
            - name: LING_ROBOT_ID
              value: kuri-1
            - name: LING_ENVIRONMENT
              value: living_room
            - name: LING_METRICS_ADDRESS
              value: "0.0.0.0:9461"
          ports:
            - name: metrics
              containerPort: 9461
          volumeMounts:
            - name: var
              mountPath: /srv/ling/var
            - name: tmp
              mountPath: /tmp
            - name: tls
              mountPath: /etc/ling/tls
              readOnly: true
          readinessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=robot-adapter/kuri-1, python, -m, ling.healthcheck, alive, robot-adapter/kuri-1, --timeout, "5"]
            periodSeconds: 15
            timeoutSeconds: 15
          livenessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=robot-adapter/kuri-1, python, -m, ling.healthcheck, alive, robot-adapter/kuri-1, --timeout, "5"]
            initialDelaySeconds: 30
            periodSeconds: 30
            timeoutSeconds: 15
            failureThreshold: 4
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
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
        - name: tls
          secret:
            secretName: kuri-1-tls
            defaultMode: 0440
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: kuri-2
spec:
  serviceName: kuri
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: robot-adapter
      app.kubernetes.io/instance: kuri-2
  template:
    metadata:
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9462"
        prometheus.io/path: /metrics
      labels:
        app.kubernetes.io/name: robot-adapter
        app.kubernetes.io/instance: kuri-2
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: robot-adapter
          image: ling/robot-adapter
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: ling-bus
            - configMapRef:
                name: ling-fleet  # the learner's fleet: it teaches only its own robots
          env:
            - name: LING_ROBOT_ID
              value: kuri-2
            - name: LING_ENVIRONMENT
              value: living_room
            - name: LING_METRICS_ADDRESS
              value: "0.0.0.0:9462"
          ports:
            - name: metrics
              containerPort: 9462
          volumeMounts:
            - name: var
              mountPath: /srv/ling/var
            - name: tmp
              mountPath: /tmp
            - name: tls
              mountPath: /etc/ling/tls
              readOnly: true
          readinessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=robot-adapter/kuri-2, python, -m, ling.healthcheck, alive, robot-adapter/kuri-2, --timeout, "5"]
            periodSeconds: 15
            timeoutSeconds: 15
          livenessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=robot-adapter/kuri-2, python, -m, ling.healthcheck, alive, robot-adapter/kuri-2, --timeout, "5"]
            initialDelaySeconds: 30
            periodSeconds: 30
            timeoutSeconds: 15
            failureThreshold: 4
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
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
        - name: tls
          secret:
            secretName: kuri-2-tls
            defaultMode: 0440
---
# The governing Service of the robots' StatefulSets (serviceName: kuri): headless and without
# ports, it gives each pod its DNS name (kuri-1-0.kuri) and routes nothing.
apiVersion: v1
kind: Service
metadata:
  name: kuri
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: robot-adapter
