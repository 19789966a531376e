// carrynet's ns-3 helper, compiled once per process by cling (carrynet.net.ns3.runtime).
#include <unistd.h>
#include <cstdio>
#include <iostream>
// One Episode: robots broadcasting UDP packets over 802.11 ad hoc, interfering nodes sending
// raw broadcast frames with Poisson arrivals, and every (packet, receiver) reception recorded
// here and read back by Python in bulk. Python crosses into ns-3 only where the loop needs
// it (a generation, a tick of a triggering policy, a mobility update: RunUntil), never per
// packet of the interferers nor per window of the plant.
namespace carrynet_ns3 {
using namespace ns3;

class Episode {
  public:
    std::vector<int64_t> rxPacket;
    std::vector<int32_t> rxRobot;
    std::vector<int64_t> rxTimeNs;
    std::vector<int64_t> onAirNs;  // PHY tx start of each robot packet (-1 until sent)

    void Build(std::string standard, std::string mode, std::string channelSettings,
               double txPowerDbm, double interfPowerDbm, double exponent, double refDistM, double refLossDb,
               double nakagamiM, uint32_t payloadBytes, uint32_t interfBytes,
               uint32_t nRobots, std::vector<double> robotXY, std::vector<double> interfXY,
               uint32_t seed, uint32_t run, int64_t capacity)
    {
        RngSeedManager::SetSeed(seed);
        RngSeedManager::SetRun(run);
        m_nRobots = nRobots;
        m_payload = payloadBytes;
        m_interfBytes = interfBytes;
        uint32_t nInterf = interfXY.size() / 2;
        m_nodes.Create(nRobots + nInterf);
        WifiHelper wifi;
        wifi.SetStandard(StandardFromName(standard));
        wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager", "DataMode", StringValue(mode),
                                     "ControlMode", StringValue(mode), "NonUnicastMode",
                                     StringValue(mode));
        YansWifiChannelHelper ch;
        ch.SetPropagationDelay("ns3::ConstantSpeedPropagationDelayModel");
        ch.AddPropagationLoss("ns3::LogDistancePropagationLossModel", "Exponent",
                              DoubleValue(exponent), "ReferenceDistance", DoubleValue(refDistM),
                              "ReferenceLoss", DoubleValue(refLossDb));
        if (nakagamiM > 0) {
            ch.AddPropagationLoss("ns3::NakagamiPropagationLossModel", "m0",
                                  DoubleValue(nakagamiM), "m1", DoubleValue(nakagamiM), "m2",
                                  DoubleValue(nakagamiM));
        }
        Ptr<YansWifiChannel> channel = ch.Create();
        YansWifiPhyHelper phy;
        phy.SetChannel(channel);
        phy.Set("TxPowerStart", DoubleValue(txPowerDbm));
        phy.Set("TxPowerEnd", DoubleValue(txPowerDbm));
        if (!channelSettings.empty()) phy.Set("ChannelSettings", StringValue(channelSettings));
        WifiMacHelper mac;
        mac.SetType("ns3::AdhocWifiMac");
        m_devs = wifi.Install(phy, mac, m_nodes);
        MobilityHelper mob;
        mob.SetMobilityModel("ns3::ConstantPositionMobilityModel");
        mob.Install(m_nodes);
        for (uint32_t i = 0; i < nRobots; ++i) SetPosition(i, robotXY[2 * i], robotXY[2 * i + 1]);
        for (uint32_t k = 0; k < nInterf; ++k)
            SetPosition(nRobots + k, interfXY[2 * k], interfXY[2 * k + 1]);
        InternetStackHelper internet;
        internet.Install(m_nodes);
        Ipv4AddressHelper addr;
        addr.SetBase("10.1.0.0", "255.255.0.0");
        addr.Assign(m_devs);
        int64_t stream = 0;
        stream += WifiHelper::AssignStreams(m_devs, stream);
        stream += ch.AssignStreams(channel, stream);
        stream += internet.AssignStreams(m_nodes, stream);
        TypeId udp = UdpSocketFactory::GetTypeId();
        InetSocketAddress bcast(Ipv4Address("10.1.255.255"), 9999);
        for (uint32_t i = 0; i < nRobots; ++i) {
            Ptr<Socket> rx = Socket::CreateSocket(m_nodes.Get(i), udp);
            rx->Bind(InetSocketAddress(Ipv4Address::GetAny(), 9999));
            rx->SetRecvCallback(MakeCallback(&Episode::Receive, this));
            m_rxSock.push_back(rx);
            Ptr<Socket> tx = Socket::CreateSocket(m_nodes.Get(i), udp);
            tx->SetAllowBroadcast(true);
            tx->Connect(bcast);
            m_txSock.push_back(tx);
            m_robotOf[m_nodes.Get(i)->GetId()] = i;
        }
        for (uint32_t k = 0; k < nInterf; ++k) {
            Ptr<ExponentialRandomVariable> gap = CreateObject<ExponentialRandomVariable>();
            gap->SetStream(stream++);
            m_gap.push_back(gap);
            m_interfRate.push_back(0.0);
            m_interfPending.push_back(false);
        }
        onAirNs.assign(capacity, -1);
        for (uint32_t k = 0; k < nInterf; ++k) {
            Ptr<WifiPhy> ip = m_devs.Get(nRobots + k)->GetObject<WifiNetDevice>()->GetPhy();
            ip->SetTxPowerStart(interfPowerDbm);
            ip->SetTxPowerEnd(interfPowerDbm);
        }
        for (uint32_t i = 0; i < nRobots; ++i) {
            m_devs.Get(i)->GetObject<WifiNetDevice>()->GetPhy()->TraceConnectWithoutContext(
                "PhyTxBegin", MakeCallback(&Episode::PhyTxBegin, this));
        }
    }

    void SetPosition(uint32_t node, double x, double y)
    {
        m_nodes.Get(node)->GetObject<MobilityModel>()->SetPosition(Vector(x, y, 0.0));
    }

    // The robots' positions from the caller's array (numpy, 2 N doubles: x0, y0, x1, ...).
    void SetRobotPositionsFrom(const double* xy)
    {
        for (uint32_t i = 0; i < m_nRobots; ++i) SetPosition(i, xy[2 * i], xy[2 * i + 1]);
    }

    // Interferer k offers rateBps (payload bits) from tNs on (0: silent).
    void ScheduleInterfererRate(uint32_t k, int64_t tNs, double rateBps)
    {
        int64_t now = Simulator::Now().GetNanoSeconds();
        Simulator::Schedule(NanoSeconds(tNs > now ? tNs - now : 0), &Episode::SetInterfererRate,
                            this, k, rateBps);
    }

    void SetInterfererRate(uint32_t k, double rateBps)
    {
        m_interfRate[k] = rateBps;
        if (rateBps > 0 && !m_interfPending[k]) {
            m_interfPending[k] = true;
            Simulator::Schedule(Seconds(NextGap(k)), &Episode::InterfererSend, this, k);
        }
    }

    // Robot `sender` hands packet `packet` to its UDP socket at txNs (now if in the past).
    void ScheduleSend(uint32_t sender, int64_t packet, int64_t txNs)
    {
        int64_t now = Simulator::Now().GetNanoSeconds();
        Simulator::Schedule(NanoSeconds(txNs > now ? txNs - now : 0), &Episode::Send, this,
                            sender, packet);
    }

    // Run the simulation up to tNs (events at tNs scheduled before this call included).
    // While it runs, file descriptor 2 goes to the log set by SetLogFd (if any).
    void RunUntil(int64_t tNs)
    {
        int64_t now = Simulator::Now().GetNanoSeconds();
        if (tNs <= now) return;
        StderrToLog guard(m_logFd);
        Simulator::Stop(NanoSeconds(tNs - now));
        Simulator::Run();
    }

    // Schedule the first nSends sends of the caller's array (set by SetSendsIn: triples
    // sender, packet, txNs, in the order ScheduleSend would have been called), then run to tNs
    // as RunUntil; returns the number of receptions recorded so far. One crossing per stop:
    // the sends are only queued by the caller between two runs (ns-3 schedules nothing in
    // between), so their events and the stop's get the same order (uids) as calling
    // ScheduleSend at once and RunUntil after.
    int64_t SendAndRun(int64_t nSends, int64_t tNs)
    {
        for (int64_t k = 0; k < nSends; ++k)
            ScheduleSend((uint32_t)m_sendsIn[3 * k], m_sendsIn[3 * k + 1], m_sendsIn[3 * k + 2]);
        RunUntil(tNs);
        return (int64_t)rxPacket.size();
    }

    // The caller's array of pending sends read by SendAndRun (int64, 3 per send).
    void SetSendsIn(const int64_t* sends) { m_sendsIn = sends; }

    // Write each reception (packet, robot, time ns) through to the caller's arrays too (numpy,
    // `room` entries each) while they have room; Python reads [from, count) as views, with no
    // copy call. Beyond `room` the receptions are only in the helper (CopyReceptions).
    void SetReceptionsOut(int64_t* packet, int64_t* robot, int64_t* timeNs, int64_t room)
    {
        m_rxPacketOut = packet;
        m_rxRobotOut = robot;
        m_rxTimeOut = timeNs;
        m_rxRoom = room;
    }

    // The log's file descriptor (-1: none) that fd 2 is pointed to inside RunUntil: one
    // dup/dup2 pair per call here, no Python context manager per window.
    void SetLogFd(int fd) { m_logFd = fd; }

    // Write each robot packet's PHY start (ns) into the caller's array too (numpy, length
    // `capacity` of Build, -1 filled by the caller), read by Python without a call per window.
    void SetOnAirOut(int64_t* out) { m_onAirOut = out; }

    int64_t NowNs() { return Simulator::Now().GetNanoSeconds(); }

    void Destroy()
    {
        m_rxSock.clear();
        m_txSock.clear();
        m_gap.clear();
        m_rxRoom = 0;
        m_sendsIn = nullptr;
        Simulator::Destroy();
    }

  private:
    static WifiStandard StandardFromName(const std::string& s)
    {
        if (s == "80211a") return WIFI_STANDARD_80211a;
        if (s == "80211g") return WIFI_STANDARD_80211g;
        if (s == "80211n") return WIFI_STANDARD_80211n;
        throw std::invalid_argument("unknown Wi-Fi standard " + s);
    }

    double NextGap(uint32_t k) { return m_gap[k]->GetValue(m_interfBytes * 8.0 / m_interfRate[k], 0.0); }

    void InterfererSend(uint32_t k)
    {
        m_interfPending[k] = false;
        if (m_interfRate[k] <= 0) return;
        // a raw broadcast frame of an IP datagram's size (payload + UDP 8 + IP 20 bytes), of
        // an EtherType no node handles: it occupies the medium, nobody processes it
        m_devs.Get(m_nRobots + k)->Send(Create<Packet>(m_interfBytes + 28),
                                        Mac48Address::GetBroadcast(), 0x88B5);
        m_interfPending[k] = true;
        Simulator::Schedule(Seconds(NextGap(k)), &Episode::InterfererSend, this, k);
    }

    void Send(uint32_t sender, int64_t packet)
    {
        std::vector<uint8_t> buf(m_payload, 0);
        std::memcpy(buf.data(), &packet, 8);
        Ptr<Packet> p = Create<Packet>(buf.data(), m_payload);
        m_uidPacket[p->GetUid()] = packet;
        m_txSock[sender]->Send(p);
    }

    void PhyTxBegin(Ptr<const Packet> p, double)
    {
        auto it = m_uidPacket.find(p->GetUid());
        if (it != m_uidPacket.end()) {
            onAirNs[it->second] = Simulator::Now().GetNanoSeconds();
            if (m_onAirOut) m_onAirOut[it->second] = onAirNs[it->second];
            m_uidPacket.erase(it);
        }
    }

    void Receive(Ptr<Socket> s)
    {
        int32_t robot = m_robotOf[s->GetNode()->GetId()];
        Ptr<Packet> p;
        while ((p = s->Recv())) {
            int64_t packet = 0;
            p->CopyData(reinterpret_cast<uint8_t*>(&packet), 8);
            int64_t k = (int64_t)rxPacket.size(), t = Simulator::Now().GetNanoSeconds();
            rxPacket.push_back(packet);
            rxRobot.push_back(robot);
            rxTimeNs.push_back(t);
            if (k < m_rxRoom) {
                m_rxPacketOut[k] = packet;
                m_rxRobotOut[k] = robot;
                m_rxTimeOut[k] = t;
            }
        }
    }

  public:
    // Copy receptions [from, size) into caller-owned arrays (numpy buffers); returns the count.
    int64_t CopyReceptions(int64_t from, int64_t* packet, int64_t* robot, int64_t* timeNs,
                           int64_t room)
    {
        int64_t n = std::min<int64_t>(room, (int64_t)rxPacket.size() - from);
        for (int64_t k = 0; k < n; ++k) {
            packet[k] = rxPacket[from + k];
            robot[k] = rxRobot[from + k];
            timeNs[k] = rxTimeNs[from + k];
        }
        return n;
    }

  private:
    // fd 2 to `fd` for the guard's life (C stdio and C++ streams flushed on both sides)
    struct StderrToLog {
        int saved = -1;
        explicit StderrToLog(int fd)
        {
            if (fd < 0) return;
            std::fflush(stderr);
            std::cerr.flush();
            std::clog.flush();
            saved = ::dup(2);
            if (saved >= 0) ::dup2(fd, 2);
        }
        ~StderrToLog()
        {
            if (saved < 0) return;
            std::fflush(stderr);
            std::cerr.flush();
            std::clog.flush();
            ::dup2(saved, 2);
            ::close(saved);
        }
    };

    int m_logFd = -1;
    int64_t* m_onAirOut = nullptr;
    const int64_t* m_sendsIn = nullptr;
    int64_t *m_rxPacketOut = nullptr, *m_rxRobotOut = nullptr, *m_rxTimeOut = nullptr;
    int64_t m_rxRoom = 0;
    uint32_t m_nRobots = 0, m_payload = 64, m_interfBytes = 1000;
    NodeContainer m_nodes;
    NetDeviceContainer m_devs;
    std::vector<Ptr<Socket>> m_rxSock, m_txSock;
    std::vector<Ptr<ExponentialRandomVariable>> m_gap;
    std::vector<double> m_interfRate;
    std::vector<bool> m_interfPending;
    std::map<uint32_t, int32_t> m_robotOf;
    std::map<uint64_t, int64_t> m_uidPacket;
};

}  // namespace carrynet_ns3
